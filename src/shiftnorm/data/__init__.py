"""What feeds training: the IterableDataset interleaving env steps, replay batches and evaluation episodes."""
