"""Configuration: the experimental protocols (presets), the resolved TOML tree, building
a plan from it."""
