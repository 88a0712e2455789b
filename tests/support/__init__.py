"""What the tests use beside the product: fault injectors for the master's runs."""
