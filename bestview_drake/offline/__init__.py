"""The offline planner: evaluate views, search them (BO, grid, random), write the ranked output."""
