"""Builders that compose plants, controllers and planners into Drake ``Diagram``s."""
