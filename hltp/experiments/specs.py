"""The training runs the experiments share, by name (``OUT/runs/NAME/seedS``).

Which switch makes which of the paper's variants (docs/experiments.md, "By hand"):
ablations A, B, C and E remove a component of the teacher, D (no FA-SNN: a GRU) and F
(no KDM: the student trained alone, HLTP++(SM)) are students, as is F′ (not in the paper:
distilled with fixed equal weights, KDM's learned weighting alone removed); the FA-SNN variants
drop the student's adaptive threshold (AST) and/or Fourier feature (FT).
"""

from __future__ import annotations

from hltp.experiments.runner import RunSpec

# The paper's student: its LSTM decoder reading the FA-SNN's features. The package's default
# student is the efficient one (hltp.models.student.StudentConfig); the paper's tables pin the
# paper's, so they mean the same whatever the defaults are.
PAPER_STUDENT = ("model.decoder.kind=lstm", "model.readout=features")

TEACHER = RunSpec("teacher", "teacher")
STUDENT = RunSpec("student", "student", PAPER_STUDENT, teacher=TEACHER)  # HLTP++: KDM against the teacher
STUDENT_ALONE = RunSpec("student_alone", "student", PAPER_STUDENT, alone=True)  # ablation F, HLTP++(SM)
STUDENT_FIXED = RunSpec("student_fixed", "student", (*PAPER_STUDENT, "objective.kdm.learned=false"),
                        teacher=TEACHER)
CSLSTM = RunSpec("cslstm", "cslstm")

TEACHER_ABLATIONS = {  # letter -> the teacher without that component
    "A": RunSpec("teacher_no_visual_pooling", "teacher", ("model.visual_pooling=false",)),
    "B": RunSpec("teacher_no_spatial_encoder", "teacher", ("model.spatial_encoder=false",)),
    "C": RunSpec("teacher_no_fusion", "teacher", ("model.fusion=false",)),
    "E": RunSpec("teacher_unimodal", "teacher", ("model.multimodal=false",)),
}
STUDENT_ABLATIONS = {
    "D": RunSpec("student_recurrent", "student", (*PAPER_STUDENT, "model.neuron=recurrent"), teacher=TEACHER),
    "F": STUDENT_ALONE,
    "F′": STUDENT_FIXED,  # not the paper's: KDM kept, only its learned weighting removed
}

FASNN_VARIANTS = {  # name -> (AST, FT, run); FA-SNN is the student itself
    "FA-SNN": (True, True, STUDENT),
    "F-SNN": (False, True, RunSpec("student_fsnn", "student", (*PAPER_STUDENT, "model.adaptive_threshold=false"),
                                   teacher=TEACHER)),
    "A-SNN": (True, False, RunSpec("student_asnn", "student", (*PAPER_STUDENT, "model.fourier=false"),
                                   teacher=TEACHER)),
    "SNN": (False, False, RunSpec("student_snn", "student",
                                  (*PAPER_STUDENT, "model.adaptive_threshold=false", "model.fourier=false"),
                                  teacher=TEACHER)),
}
