"""Tools of the ldog stack, one subpackage per concern (each imports only the ones before it):
``recording`` and ``faults``, then ``analysis``, then ``bringup``, then ``experiments``."""
