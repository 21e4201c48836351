// Showing errors where they belong: each `{loc, msg}` next to the field named by the
// last element of `loc`, anything else at the form's own error line.

/** Clear every error message in `root`. */
export function clearErrors(root) {
  for (const el of root.querySelectorAll("[data-error-for]")) el.textContent = "";
  for (const el of root.querySelectorAll("[aria-invalid]")) el.removeAttribute("aria-invalid");
}

/** Show an ApiError (or any Error) in `root`'s `[data-error-for=…]` elements. */
export function showErrors(root, error) {
  clearErrors(root);
  const detail = error.detail ?? [{ loc: [], msg: error.message }];
  for (const item of detail) {
    // loc is like ["body", "from_room"] or ["body", "definition", "subtasks[0]", …]:
    // walk back to the nearest name this form has a slot for.
    const names = [...(item.loc ?? [])].reverse().map(String);
    const name = names.find((n) => root.querySelector(`[data-error-for="${CSS.escape(n)}"]`));
    const slot = root.querySelector(`[data-error-for="${CSS.escape(name ?? "_form")}"]`);
    if (!slot) continue;
    const where = name && item.loc.length > 2 ? `${item.loc.slice(1).join(".")}: ` : "";
    slot.textContent = slot.textContent ? `${slot.textContent}; ${where}${item.msg}` : `${where}${item.msg}`;
    const field = name && root.querySelector(`[name="${CSS.escape(name)}"]`);
    if (field) field.setAttribute("aria-invalid", "true");
  }
}

/** Parse JSON from a textarea, or throw an error shaped like the API's for `field`. */
export function parseJsonField(text, field) {
  try {
    const value = JSON.parse(text);
    if (value === null || typeof value !== "object" || Array.isArray(value)) {
      throw new SyntaxError("expected a JSON object, like {\"subtasks\": [...]}");
    }
    return value;
  } catch (err) {
    const e = new Error(err.message);
    e.detail = [{ loc: ["body", field], msg: `not valid JSON: ${err.message}`, type: "json" }];
    throw e;
  }
}

/** An error shaped like the API's, for a field the page itself found wrong. */
export function fieldError(field, msg) {
  return Object.assign(new Error(msg), { detail: [{ loc: ["body", field], msg, type: "value_error" }] });
}

/** Run `action` with the form's submit button disabled, showing errors if it throws. */
export async function submitting(form, action) {
  const button = form.querySelector("[type=submit]");
  clearErrors(form);
  if (button) button.disabled = true;
  try {
    return await action();
  } catch (err) {
    showErrors(form, err);
    return undefined;
  } finally {
    if (button) button.disabled = false;
  }
}

/**
 * An error message belongs to the action that caused it: editing a field clears that
 * field's message and its form's, and any later action elsewhere (a button, another
 * form) clears every other form's messages and the page's error lines.
 */
export function clearErrorsOnLaterActions(root = document) {
  const forget = (keep) => {
    for (const form of root.querySelectorAll("form")) if (form !== keep) clearErrors(form);
    for (const line of root.querySelectorAll(".form-error[id]")) if (!keep?.contains(line)) line.textContent = "";
  };
  root.addEventListener("input", (event) => {
    const form = event.target.closest?.("form");
    if (!form || !event.target.name) return;
    for (const slot of form.querySelectorAll(`[data-error-for="${CSS.escape(event.target.name)}"], [data-error-for="_form"]`)) slot.textContent = "";
    event.target.removeAttribute("aria-invalid");
  });
  // capture: runs before the action's own handler, which may show a fresh error
  root.addEventListener("click", (event) => {
    const button = event.target.closest?.("button");
    if (button) forget(button.closest("form"));
  }, true);
  root.addEventListener("submit", (event) => forget(event.target), true);
}
