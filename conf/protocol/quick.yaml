# For tests and smoke runs: the same steps, at most 3 of them.
name: quick
max_steps: 3
drag_distance_m: 0.08
flat_threshold: 0.99
max_relative_coverage: 1.15   # R above it: something else in view; stops as bad_view, not flat
on_unreachable: next          # a drag the arm refuses: ask the method again (its next point); stop: end the trial
max_refusals: 10              # (on_unreachable: next) refused points a step, at most
stop_at_flat: true            # stop once R > flat_threshold; false: always max_steps drags
view: follow                  # follow: the observe pose moves over the cloth when it slid; fixed: never moves
follow_tolerance_m: 0.03      # (view: follow) how far the cloth's centre may lie from the view's before it moves
