"""Identifying the user's film from the bench's own sessions (docs/identification.md).

One idea per module: `parameters` (what may be fitted and how it is scaled), `datasets`
(the recorded quantities the model predicts, read from sessions), `history` (the film
along a session's voltage history: the creep model), `residuals` (data against model),
`fit` (least squares), `identifiability` (what the Fisher information says the data
determine), `output` (the fitted actuator file), `hidden_film` (a film the model does not
know, for the virtual bench).
"""
