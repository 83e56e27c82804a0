# Diffuser: isotropic DDPM, x0-prediction (Diffuser's Maze2D choice), start/goal inpainting.
kind: diffuser
prediction: x0
inpaint: true
