# Sourced by the training scripts (held-out-family-data.sh, gpu-train.sh): the style families of
# `tapvision synth --styles` (src/synth/style.rs, docs/synth-eval.md "Style families") that a
# family can be held out of, and a check that a name is one of them.
FAMILIES="bark panel marks background light camera geometry"
is_family() { case " $FAMILIES " in *" $1 "*) return 0 ;; *) return 1 ;; esac; }
