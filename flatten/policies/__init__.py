"""The methods (conf/method/): each a dataclass of its parameters with `act(obs, rng) ->
Action` (base.py: Observation, Action, PolicyBase); `registry.py` makes one by name. This
file imports nothing, so importing the contract (`flatten.policies.base`) loads no method."""
