"""Result files and figures of any problem (no problem is named here: see each module)."""
