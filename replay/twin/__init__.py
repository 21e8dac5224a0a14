"""MuJoCo Go1 twin: plant, nominal controller, scenarios, log writing."""
