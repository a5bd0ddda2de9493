"""Built-in algorithms, one module per family; each registers through ``mlauvv_register``."""
