"""Linear corotational FEM on tetrahedra: static model, per-step state, kernels, explicit stepper."""
