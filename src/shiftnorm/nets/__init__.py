"""Networks: the conv encoders (DrQ-v2's, F.3's BatchNorm one), actor and critic MLPs, exploration noise."""
