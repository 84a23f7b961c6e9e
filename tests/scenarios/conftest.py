"""Mutation testing: in mutmut's stats run (which maps each test to the functions it reaches)
every test builds its set-ups itself, so a set-up cached by an earlier test does not hide the
set-up rules from the tests that check them. Outside that run nothing changes."""

import os

import pytest


@pytest.fixture(autouse=True)
def _setups_uncached_in_the_mutation_stats_run():
    if os.environ.get("MUTANT_UNDER_TEST") == "stats":
        from notc_pin.scenarios import setup

        setup._paper_setup_cached.cache_clear()
        setup._urdf_setup_cached.cache_clear()
    yield
