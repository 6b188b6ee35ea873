"""DeepMind Control pixel environments: action repeat, frame stack, camera, rendering, seeding."""
