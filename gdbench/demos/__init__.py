"""Demonstrations for training (scripted-expert episodes in the robomimic/LIBERO HDF5 layout) and
their depth, optical-flow and scene-flow sidecars."""
