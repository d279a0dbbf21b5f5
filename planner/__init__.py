"""Pure planning: maps, roadmap, costs, objectives f1-f4/F, ACO, baselines, reservations."""
