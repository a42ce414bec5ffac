# TEMPORARY placeholder, being replaced by the SCA helper. Not to be committed.
from dataclasses import dataclass
@dataclass
class SCAInfo:
    iterations: int = 0
def sca(H, powers, noise_power, **kw):
    raise NotImplementedError
