"""Packaged YAML configs: defaults, speed/accuracy profiles, material presets."""
