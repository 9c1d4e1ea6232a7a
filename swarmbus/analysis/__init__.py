"""What a run did, from its recording alone: metrics, latency chains through the messages' parents, figures."""
