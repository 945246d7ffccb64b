"""Problem generators (floor 4): reproducible random problems that plain Fast Downward solves.

:data:`GENERATORS` is the registry of problem families (entry-point group ``llmflax.generators``):
``mazenamo``, ``sokomindplus``, ``difficultlogistics`` and the object-rich IPC variants ``blocks``,
``logistics``, ``miconic``, each a :class:`~.common.ProblemFamily`
subclass built from keyword parameters; :func:`~.generate.generate_family` is the shared loop
(draw, filter, plan, validate, label, index) and ``llmflax gen-problems`` the command.
"""

from ..errors import ProblemGenerationError
from ..registry import Registry

GENERATORS = Registry("generators", {"mazenamo": "up_llmflax.generators.mazenamo:MazeNamoFamily",
                                     "sokomindplus": "up_llmflax.generators.sokomindplus:SokomindPlusFamily",
                                     "difficultlogistics": "up_llmflax.generators.difficultlogistics:"
                                                           "DifficultLogisticsFamily",
                                     "blocks": "up_llmflax.generators.blocks:BlocksFamily",
                                     "logistics": "up_llmflax.generators.logistics:LogisticsFamily",
                                     "miconic": "up_llmflax.generators.miconic:MiconicFamily"},
                      what="problem family", error=ProblemGenerationError)

__all__ = ["GENERATORS"]
