"""The five controllers of the thesis (Table 6.1), one module each, sharing :mod:`.base`."""
