"""URDFs written by the tests, with known masses and lengths."""
