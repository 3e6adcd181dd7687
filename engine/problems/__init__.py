"""One module per test case: its set-up, exact solution and diagnostics."""
