"""The scenario model, defined in `bus.scenario` (the runtime's own package) and named here too, where the
loader and the tools that read scenarios find it."""
from bus.scenario import Event, RoleSpec, Scenario

__all__ = ["Event", "RoleSpec", "Scenario"]
