"""Plan generation (ORION Algorithm 1): keyframes and Open-world Object Graphs."""
