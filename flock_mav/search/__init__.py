"""`flock-mav search`: bounded exhaustive search over k-bounded SSYNC schedules (issue 18)."""
