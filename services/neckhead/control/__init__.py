"""Closed-loop control: controllers for the loop, evaluation on scenarios, closed-loop data aggregation."""
