"""Run layer: the step loop (:mod:`.solver`), open boundaries, tracking, guards and the output schedule."""
