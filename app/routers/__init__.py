"""One router per tag; ``app.main`` gathers them."""
