"""Experiments: sweep designs, running them into a results folder, and their summaries, for
one vehicle and for fleets."""
