"""Test-suite settings shared by every test module."""

from hypothesis import settings

# Property tests draw the same examples on every run: CI stays reproducible, and a failure
# seen once is seen again. Tests set their own example counts on top of this profile.
settings.register_profile("geopeg", derandomize=True, deadline=None)
settings.load_profile("geopeg")
