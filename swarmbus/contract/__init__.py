"""What a plugin author sees: hooks, Plugin and param, messages and their schemas, errors, the planner's
single-query interface and a bus-free test harness. Imports nothing else of swarmbus."""
