"""clamp_reference: Zoned velocity reference profile generator."""
