"""The blackboard bus: keys, envelopes, ownership, transports, conductor, participant runtime, R250."""
