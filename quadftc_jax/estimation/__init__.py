"""Fault estimators that feed sigma-hat and d-hat to the controller."""
