"""The framework's hello-world: counters that read each other, draw random numbers, run at different rates."""
