"""The run against experiments and the paper: figures of merit and comparison plots."""
