"""Reading a run: metrics, obstacle contacts, fall traces, the report and its plots, the video."""
