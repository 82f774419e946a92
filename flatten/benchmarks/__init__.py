"""The benchmarks behind `python -m flatten.bench` (flatten/bench.py, the entry point): the
perception's milliseconds a frame (`perception`), a backend's simulation figures and a quick
trial (`sim`), where a paper trial's wall time goes by stage (`trial`, timed by
`stage_clock`), the methods side by side (`methods`), the arm's reach around the towel
(`reach`) and what each operator style leaves (`wrinkles`)."""
