"""Fault injection: the fault models, the relay node that applies them, the fault table."""
