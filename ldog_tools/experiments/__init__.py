"""The paper's experiments: Table I and the other sweeps, their trials, runner, tables and tracking."""
