"""FMU scripts (one folder each, unique module names sfmi_*)."""
