"""Pictures and reports: the headless preview renderer, the model's figures, the Markdown/CSV report."""
