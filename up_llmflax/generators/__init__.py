"""Per-domain random problem families for :mod:`up_llmflax.generate_problems`."""
