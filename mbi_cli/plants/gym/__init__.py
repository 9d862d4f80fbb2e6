"""Any Gymnasium environment with a Box action space: ``spec`` registers ``plant.type:
gymnasium`` (the wrapper, its validation and scripted demonstrators)."""
