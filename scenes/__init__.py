"""The scene scripts shipped with sandbox, one scene per file (installed as `sandbox.scene_scripts`)."""
