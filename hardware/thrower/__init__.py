"""The mechanical thrower's trigger."""
