"""The parts of `benchmarks/gpu_check.py`: what to run (`plan`), the time budget and check records
(`runner`), comparisons of outputs (`compare`), the checks themselves (`correctness`, `training`,
`speed`) and the JSON and markdown report (`report`)."""
