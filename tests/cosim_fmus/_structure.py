"""Shared by the test FMUs: declare output dependencies in the ModelStructure.

PythonFMU writes ``<Unknown index=.../>`` without ``dependencies``, which FMI 2.0 reads as
"depends on every input". The test FMUs declare it explicitly: ``FEEDTHROUGH`` maps an output
name to the inputs it depends on directly; every other output depends on no input directly.
"""

from pythonfmu import Fmi2Causality, Fmi2Slave


class DeclaredSlave(Fmi2Slave):
    """An Fmi2Slave whose modelDescription lists each output's direct dependencies."""

    FEEDTHROUGH: dict[str, tuple[str, ...]] = {}

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        index = {v.name: i + 1 for i, v in enumerate(self.vars.values())}
        outputs = [v for v in self.vars.values() if v.causality == Fmi2Causality.output]
        for unknown, variable in zip(root.iter("Unknown"), outputs, strict=True):
            inputs = self.FEEDTHROUGH.get(variable.name, ())
            unknown.set("dependencies", " ".join(str(index[n]) for n in inputs))
        return root
