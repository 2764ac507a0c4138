"""Policies (paper Algorithm 2) as plain functions; the Drake systems in
``orion_drake.systems`` wrap them."""
