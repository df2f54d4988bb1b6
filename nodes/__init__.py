"""Builders of geometry-node and shader node groups, get-or-create by versioned name."""
