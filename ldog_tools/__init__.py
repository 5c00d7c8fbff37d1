"""Tools of the ldog stack: bag recording and replay, scripted runs, reports."""
